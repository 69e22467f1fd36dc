"""dexplore.data"""
