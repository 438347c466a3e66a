"""The learning half (DESIGN §12-13): noise schedules, encoders, generator, discriminator."""
