"""Convex parts: the `decompose` stage (CoACD) and the parts file it writes, which `label`,
`resimulate` and the pictures read."""
