"""Deployment: the predictor (generate, score, filter, refine, align), the `infer` CLI, the grasp
server and its client, the wire format, point-cloud input, and pictures of grasps."""
