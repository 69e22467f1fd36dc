"""dexplore.assets"""
