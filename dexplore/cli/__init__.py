"""dexplore.cli"""
