"""dexplore.viewer"""
