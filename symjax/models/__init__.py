"""Flax NNX models: binary bottleneck, encoders, decoder, the effect network."""
