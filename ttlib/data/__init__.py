"""ttlib.data"""
