"""dexplore.learn"""
