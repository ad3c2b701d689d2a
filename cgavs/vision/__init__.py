"""cgavs.vision"""
