"""The simulated robot and rooms (MuJoCo). Plugs into the robot software only through hardware/.

Ground truth (true poses, object boxes, segmentation) is exposed here for evaluation code only:
mapping/, nav/, skills/ and behaviors/ never import this package (tests/test_import_boundary.py).
"""
