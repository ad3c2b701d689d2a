"""cgavs.cga"""
