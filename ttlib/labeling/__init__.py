"""ttlib.labeling"""
