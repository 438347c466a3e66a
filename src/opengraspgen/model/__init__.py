"""The learning half (docs/design.md §12-13): noise schedules, encoders, generator, discriminator."""
