"""ttlib.bench"""
