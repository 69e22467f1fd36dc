"""dexplore.sim"""
