"""cgavs.robot"""
