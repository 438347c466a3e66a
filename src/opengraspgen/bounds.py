"""The range of every numeric parameter of params.yaml, checked when the file is loaded
(`opengraspgen.config.from_dict`): every int or float field, and every number of a tuple or list
field, of every section's dataclass must lie in `BOUNDS["<Class>.<field>"] = (lo, hi)`, both ends
included (`None` of an optional field is not checked; floats must also be finite).

The rule for a range: it is what a real robot, material, sensor or machine (a 2-core laptop up to
a GPU farm) can have, taken from specs and physics, generous and never fitted to the values in
use. A value outside it is a typo or a unit error (mm for m, degrees for rad, ms for s); caught
here, it fails at load in one line naming the key, instead of hanging a stage, taking GBs of
memory, or failing after hours of work. The sections' own `validate` methods still check the
relations between fields (min < max, shares summing to 1, divisibility).
"""

from __future__ import annotations

import math

INF = float("inf")
SEED = (0, 2**63 - 1)  # any non-negative 64-bit seed
WORKERS = (0, 1024)  # processes / threads; 0 = all cores; 1024: a very large single node
STEPS = (1, 10_000_000)  # optimiser steps or step intervals
WIDTH = (1, 65_536)  # network widths
POINTS = (1, 1_000_000)  # point / grasp counts held in memory at once
FRACTION = (0.0, 1.0)
PI = math.pi

BOUNDS: dict[str, tuple[float, float]] = {
    # ProceduralParams (objects.procedural:)
    "ProceduralParams.count": (0, 10_000),  # objects per family; 0 = off (10^8 took 3.2 GB)
    "ProceduralParams.seed": SEED,
    # YcbParams (objects.ycb:)
    "YcbParams.max_objects": (0, 1_000),  # 0 = no limit; YCB has 78 meshes (more is harmless)
    # FolderParams (objects.folder:)
    "FolderParams.scale": (1e-6, 1e3),  # file units -> m: micrometres (1e-6) .. kilometres (1e3)
    # ObjectsParams (objects:)
    "ObjectsParams.density": (1.0, 25_000.0),  # kg/m^3: aerogel-ish foam .. above osmium (22 590)
    "ObjectsParams.test_fraction": (1e-6, 1 - 1e-6),  # share of the test split, in (0, 1)
    "ObjectsParams.seed": SEED,
    "ObjectsParams.max_faces": (100, 10_000_000),  # faces; 10^7 is a ~1 GB scan mesh
    "ObjectsParams.min_size": (1e-4, 1.0),  # m, smallest largest-extent: 0.1 mm .. 1 m
    "ObjectsParams.max_size": (1e-3, 100.0),  # m, largest largest-extent: 1 mm .. 100 m
    "ObjectsParams.workers": (1, 1024),  # processes (1 = in this process)
    # CoacdSetting (decompose.coacd:, decompose.coarse:)
    "CoacdSetting.threshold": (1e-4, 1.0),  # concavity / bbox diagonal, CoACD: (0, 1]
    "CoacdSetting.max_convex_hull": (1, 10_000),  # parts per object (MuJoCo: one geom each)
    "CoacdSetting.preprocess_resolution": (1, 1_000),  # voxels per axis (1000^3 = 10^9 voxels)
    "CoacdSetting.resolution": (1, 1_000_000),  # surface samples (CoACD default 2000)
    "CoacdSetting.mcts_iterations": (1, 100_000),  # per cut (CoACD default 150)
    "CoacdSetting.mcts_nodes": (1, 10_000),  # cut candidates per node (CoACD default 20)
    "CoacdSetting.mcts_max_depth": (1, 20),  # tree depth: cost grows exponentially (default 3)
    "CoacdSetting.max_ch_vertex": (4, 100_000),  # vertices per hull; 4 = a tetrahedron
    "CoacdSetting.seed": (0, 2**32 - 1),  # CoACD takes an unsigned 32-bit seed
    # DecomposeParams (decompose:)
    "DecomposeParams.time_limit_s": (1e-3, 86_400.0),  # s, per mesh: up to a day
    "DecomposeParams.coarse_time_limit_s": (1e-3, 86_400.0),  # s, per mesh: up to a day
    "DecomposeParams.min_part_volume": (0.0, 1e-3),  # m^3: 0 .. a 10 cm cube (mm^3 typed: 1.0)
    "DecomposeParams.quality_samples": (1, 10_000_000),  # Monte-Carlo points (10^7: ~240 MB)
    "DecomposeParams.workers": WORKERS,
    # SamplerParams (sampler:)
    "SamplerParams.n_grasps": POINTS,  # grasps per object (ACRONYM / GraspGen: 2000)
    "SamplerParams.cone_half_angle": (1e-6, PI / 2),  # rad, ray cone about the inward normal
    "SamplerParams.n_rolls": (1, 3_600),  # rolls per contact pair: down to 0.1 deg apart
    "SamplerParams.collision_tolerance": (0.0, 0.1),  # m, kept clearance: 0 .. 10 cm
    "SamplerParams.surface_spacing": (1e-6, 0.01),  # m, sample spacing (validate: <= 1 cm)
    "SamplerParams.batch_points": (1, 10_000_000),  # surface points per round
    "SamplerParams.max_rounds": (1, 100_000),  # rounds before giving up
    "SamplerParams.suction_cone_half_angle": (1e-6, PI / 2),  # rad, approach cone of suction
    # SimParams (sim:)
    "SimParams.timestep": (1e-6, 0.01),  # s, physics step (validate: <= 10 ms)
    "SimParams.iterations": (1, 10_000),  # solver iterations per step (MuJoCo default 100)
    "SimParams.ls_iterations": (1, 10_000),  # line-search iterations (MuJoCo default 50)
    "SimParams.tolerance": (0.0, 1.0),  # solver tolerance, unitless (MuJoCo default 1e-8)
    "SimParams.impratio": (1e-3, 1_000.0),  # frictional/normal impedance (MuJoCo default 1)
    "SimParams.condim": (1, 6),  # MuJoCo contact dimensionality: 1, 3, 4 or 6
    "SimParams.friction": (1e-3, 2.0),  # sliding coefficient: PTFE ~0.04 .. soft rubber ~2
    "SimParams.finger_friction": (1e-3, 2.0),  # sliding coefficient of the finger body
    "SimParams.contact_patch_radius": (0.0, 0.05),  # m, rubber contact patch: < a pad's size
    "SimParams.solref_timeconst": (1e-5, 1.0),  # s, contact stiffness (>= 2 * timestep)
    "SimParams.solref_dampratio": (0.0, 10.0),  # contact damping ratio (1 = critical)
    "SimParams.solimp": (1e-6, 1.0),  # d0, dwidth in (0, 1) (MuJoCo clamps); width in m
    "SimParams.contact_margin": (0.0, 0.05),  # m, contact skin: 0 .. 5 cm
    "SimParams.weld_timeconst": (1e-5, 1.0),  # s, hand-to-mocap weld stiffness
    "SimParams.fingertip_radius": (0.0, 0.05),  # m, tip rounding: < a finger's width
    "SimParams.pad_edge": (0.0, 0.05),  # m, pad end band: < a pad's length
    "SimParams.finger_recess": (0.0, 0.05),  # m, finger face set-back
    "SimParams.finger_kp": (1.0, 1e7),  # N/m, servo gain (above ~15 000 unstable at 2 ms)
    "SimParams.finger_force_limit": (0.01, 5_000.0),  # N: Franka Hand 70 cont./140 max,
    #   Robotiq 2F-85 235 N, large industrial jaws a few kN
    "SimParams.finger_damping": (0.0, 1e5),  # N s/m, slide-joint damping
    "SimParams.closing_speed": (1e-4, 2.0),  # m/s per finger: Franka 0.05, Robotiq 0.15,
    #   fast pneumatic jaws ~1
    "SimParams.stall_speed": (0.0, 1.0),  # m/s; 0 = always run close_time
    "SimParams.penetration_tolerance": (0.0, 0.05),  # m, initial-collision threshold
    "SimParams.depenetration_steps": (0, 10_000),  # steps at t=0
    "SimParams.close_time": (1e-3, 10.0),  # s, closing phase (a Franka hand closes in ~1 s)
    "SimParams.hold_time": (0.0, 10.0),  # s
    "SimParams.shake_translation_amplitude": (0.0, 1.0),  # m: < a Franka's 0.855 m reach
    "SimParams.shake_translation_frequency": (1e-3, 100.0),  # Hz: arms shake at a few Hz
    "SimParams.shake_translation_cycles": (0, 1_000),  # 0 = off
    "SimParams.shake_rotation_amplitude": (0.0, 2 * PI),  # rad, one full turn at most
    "SimParams.shake_rotation_frequency": (1e-3, 100.0),  # Hz
    "SimParams.shake_rotation_cycles": (0, 1_000),  # 0 = off
    "SimParams.tug_acceleration": (0.0, 100.0),  # m/s^2: 0 .. ~10 g (9.81 = own weight)
    "SimParams.tug_ramp_time": (0.0, 10.0),  # s
    "SimParams.tug_hold_time": (0.0, 10.0),  # s
    "SimParams.settle_time": (0.0, 10.0),  # s
    "SimParams.max_slip_rotation": (0.0, PI),  # rad; null = off
    "SimParams.max_slip_translation": (0.0, 1.0),  # m; null = off
    "SimParams.lost_time": (0.0, 10.0),  # s without finger contact
    "SimParams.check_every": (1, 100_000),  # steps between outcome checks
    "SimParams.max_speed": (1e-3, 1e6),  # m/s or rad/s, instability threshold
    # LabelParams (label:)
    "LabelParams.seed": SEED,
    "LabelParams.workers": WORKERS,
    # KappaParams (kappa:)
    "KappaParams.min_positives": (0, 1_000_000),  # positives per object (<= n_grasps' bound)
    # CloudParams (clouds:)
    "CloudParams.num_points": POINTS,  # points per cloud (GraspGen: 2048-3500)
    "CloudParams.partial_fraction": FRACTION,
    "CloudParams.camera_distance": (0.01, 10.0),  # m: depth cameras see ~0.1 .. 10 m
    "CloudParams.fov_deg": (0.1, 179.9),  # degrees, pinhole: (0, 180)
    "CloudParams.image_size": (8, 8_192),  # pixels per side (8192^2 = 67 M rays per view)
    "CloudParams.depth_noise": (0.0, 0.1),  # m, std: real sensors ~1 mm .. 1 cm
    "CloudParams.outlier_fraction": (0.0, 0.5),  # share of points (validate: <= 0.5)
    "CloudParams.outlier_max_offset": (0.005, 1.0),  # m, >= pointcloud.MIN_OFFSET (5 mm)
    "CloudParams.visible_radius": (1e-6, 1.0),  # m
    "CloudParams.min_visible_points": (1, 8_192**2),  # ray hits, <= image_size^2
    # TrainGeneratorParams (train_generator:)
    "TrainGeneratorParams.seed": SEED,
    "TrainGeneratorParams.steps": STEPS,
    "TrainGeneratorParams.batch_objects": WIDTH,  # objects per global batch
    "TrainGeneratorParams.grasps_per_object": (1, 100_000),  # per object per step (official 500)
    "TrainGeneratorParams.lr": (1e-8, 1.0),  # AdamW peak learning rate
    "TrainGeneratorParams.weight_decay": (0.0, 10.0),  # AdamW decoupled decay
    "TrainGeneratorParams.warmup_steps": (0, 10_000_000),
    "TrainGeneratorParams.lr_final_fraction": FRACTION,
    "TrainGeneratorParams.grad_clip": (0.0, 1e6),  # max gradient norm; 0 = off
    "TrainGeneratorParams.val_fraction": FRACTION,  # validate: [0, 1)
    "TrainGeneratorParams.val_every": STEPS,
    "TrainGeneratorParams.val_grasps": POINTS,
    "TrainGeneratorParams.log_every": STEPS,
    "TrainGeneratorParams.partial_views": (0, 1_000),  # renders per object kept in memory
    "TrainGeneratorParams.threads": WORKERS,
    "TrainGeneratorParams.ema_decay": FRACTION,  # validate: [0, 1); 0 = off
    # PointNet2Config (train_generator.model.encoder.pointnet2:), kappa-scaled lengths
    "PointNet2Config.npoints": POINTS,  # FPS centres per layer
    "PointNet2Config.radii": (1e-4, 100.0),  # kappa * m (kappa ~4: 25 um .. 25 m)
    "PointNet2Config.nsamples": (1, 4_096),  # neighbours per ball
    "PointNet2Config.mlps": WIDTH,
    "PointNet2Config.global_mlp": WIDTH,
    "PointNet2Config.out_dim": WIDTH,
    # PTv3Config (train_generator.model.encoder.ptv3:), kappa-scaled lengths
    "PTv3Config.grid_size": (1e-6, 100.0),  # kappa * m, stage-0 voxel edge
    "PTv3Config.code_bits": (1, 16),  # bits per axis (validate: <= 16)
    "PTv3Config.patch_size": (1, 16_384),  # points per attention patch (cost ~ size^2)
    "PTv3Config.channels": WIDTH,
    "PTv3Config.depths": (1, 256),  # blocks per stage
    "PTv3Config.num_heads": (1, 1_024),  # heads per stage
    "PTv3Config.pool_strides": (2, 1_024),  # voxel growth factor, a power of two
    "PTv3Config.mlp_ratio": (0.01, 64.0),  # block MLP width / channels (usual 4)
    "PTv3Config.out_dim": WIDTH,
    # GeneratorConfig (train_generator.model:)
    "GeneratorConfig.hidden": (8, 65_536),  # validate: >= 8, a multiple of 4 (official 1536)
    "GeneratorConfig.n_res_blocks": (0, 1_000),
    "GeneratorConfig.time_embed_dim": WIDTH,
    "GeneratorConfig.fourier_bands": (0, 32),  # 2^k pi x: beyond ~2^24 float32 has no digits
    # ScheduleConfig (train_generator.model.translation_schedule:, rotation_schedule:)
    "ScheduleConfig.num_steps": (1, 100_000),  # T (GraspGen 10, DDPM 1000)
    "ScheduleConfig.beta_start": (1e-8, 1.0),  # a variance per step, in (0, 1)
    "ScheduleConfig.beta_end": (1e-8, 1.0),
    "ScheduleConfig.cosine_s": FRACTION,  # offset (Nichol & Dhariwal: 0.008)
    "ScheduleConfig.max_beta": (1e-8, 1.0),  # validate: (0, 1]
    "ScheduleConfig.logsnr_max": (-30.0, 30.0),  # log SNR: exp(+-30) is float32's end
    "ScheduleConfig.logsnr_min": (-30.0, 30.0),
    # SampleParams (sample_on_generator:)
    "SampleParams.seed": SEED,
    "SampleParams.grasps_per_cloud": POINTS,
    "SampleParams.score_draws": (1, 10_000),  # noise draws per timestep
    "SampleParams.threads": WORKERS,
    "SampleParams.noise_scale": FRACTION,  # validate: [0, 1]
    "SampleParams.sample_steps": (0, 100_000),  # reverse steps, at most; 0 = all T
    # ResimulateParams (resimulate:)
    "ResimulateParams.workers": WORKERS,
    # TrainDiscriminatorParams (train_discriminator:)
    "TrainDiscriminatorParams.seed": SEED,
    "TrainDiscriminatorParams.steps": STEPS,
    "TrainDiscriminatorParams.batch_grasps": POINTS,  # grasps per global batch
    "TrainDiscriminatorParams.lr": (1e-8, 1.0),
    "TrainDiscriminatorParams.weight_decay": (0.0, 10.0),
    "TrainDiscriminatorParams.warmup_steps": (0, 10_000_000),
    "TrainDiscriminatorParams.lr_final_fraction": FRACTION,
    "TrainDiscriminatorParams.grad_clip": (0.0, 1e6),  # 0 = off
    "TrainDiscriminatorParams.hard_mining_keep": (1e-6, 1.0),  # share, validate: (0, 1]
    "TrainDiscriminatorParams.embed_views": (1, 1_000),  # cached clouds per object
    "TrainDiscriminatorParams.free_space_margin": (0.0, 10.0),  # m beyond the object's radius
    "TrainDiscriminatorParams.hidden": WIDTH,
    "TrainDiscriminatorParams.fourier_bands": (0, 32),  # as GeneratorConfig.fourier_bands
    "TrainDiscriminatorParams.n_res_blocks": (0, 1_000),
    "TrainDiscriminatorParams.val_every": STEPS,
    "TrainDiscriminatorParams.log_every": STEPS,
    "TrainDiscriminatorParams.threads": WORKERS,
    # LocalGeometryParams (train_discriminator.local_geometry:, train_generator.local_geometry:)
    "LocalGeometryParams.points": (0, 4_096),  # neighbours of the TCP; 0 = off
    "LocalGeometryParams.cloud_points": POINTS,  # the thinned cloud
    "LocalGeometryParams.scale": (1e-4, 10.0),  # m: 0.1 mm .. 10 m, a gripper's half opening
    "LocalGeometryParams.widths": WIDTH,
    # LocalGeometryConfig (a network's `local`, built from local_geometry: and the gripper; as a
    # key of train_generator.model it is refused)
    "LocalGeometryConfig.points": (1, 4_096),
    "LocalGeometryConfig.cloud_points": POINTS,
    "LocalGeometryConfig.scale": (1e-4, 10.0),
    "LocalGeometryConfig.widths": WIDTH,
    "LocalGeometryConfig.tcp": (-10.0, 10.0),  # m, the grasp centre in the gripper's base frame
    "LocalGeometryConfig.kappa": (1e-3, 1e6),  # 1/m: objects from a kilometre to a micrometre
    # BatchMix (train_discriminator.mix_on_generator:, mix_offline:), shares summing to 1
    "BatchMix.on_generator_pos": FRACTION,
    "BatchMix.on_generator_neg": FRACTION,
    "BatchMix.offline_pos": FRACTION,
    "BatchMix.offline_neg": FRACTION,
    "BatchMix.free_space": FRACTION,
    # EvaluateParams (evaluate:)
    "EvaluateParams.seed": SEED,
    "EvaluateParams.grasps_per_cloud": POINTS,  # official inference: 200
    "EvaluateParams.score_draws": (1, 10_000),
    "EvaluateParams.trans_radius": (1e-6, 1.0),  # m, coverage radius (design: 1 cm)
    "EvaluateParams.rot_radius": (0.0, PI),  # rad
    "EvaluateParams.bootstrap": (1, 1_000_000),  # resamples
    "EvaluateParams.workers": WORKERS,
    "EvaluateParams.threads": WORKERS,
    "EvaluateParams.fit_objects": (0, 100_000),  # training objects also evaluated; 0 = none
    "EvaluateParams.near_pi": (1e-6, PI),  # rad, validate: (0, pi)
    "EvaluateParams.noise_scale": FRACTION,  # validate: [0, 1]
    "EvaluateParams.sample_steps": (0, 100_000),  # reverse steps, at most; 0 = all T
    # CloudFilterParams (evaluate.cloud_filter:)
    "CloudFilterParams.margin": (0.0, 0.1),  # m, inside depth (sensor noise ~1.5 mm)
    "CloudFilterParams.max_points_inside": (0, 1_000_000),  # cloud points
    "CloudFilterParams.min_points_between": (0, 1_000_000),  # cloud points; 0 = off
    # RefineParams (evaluate.refine:)
    "RefineParams.max_shift": (0.0, 0.5),  # m: < the widest gripper opening
    "RefineParams.max_backoff": (0.0, 0.5),  # m
    "RefineParams.step": (1e-6, 0.5),  # m, retreat increment
    "RefineParams.margin": (0.0, 0.1),  # m, as CloudFilterParams.margin
    "RefineParams.min_points_between": (1, 1_000_000),  # cloud points
}
