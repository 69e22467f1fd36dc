"""dexplore.env"""
