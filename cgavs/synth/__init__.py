"""cgavs.synth"""
