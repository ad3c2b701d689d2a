"""cgavs.control"""
