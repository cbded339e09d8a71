"""The PC side: serial link, decoding, measurement model, pose solving, tracking and outputs."""
