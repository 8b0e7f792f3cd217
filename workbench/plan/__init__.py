"""The planning core: one module per stage (segment, layers, rectangles, lines, path), the cached
:class:`~workbench.plan.pipeline.Pipeline`, and every planner behind one call,
:func:`workbench.plan.alternatives.plan`.

May import only errors, frames, params and part (numpy, scipy, shapely, trimesh, scikit-learn):
never the robot, the simulator, the exports, the browser or viser, so it runs headless (CLI,
notebook). Nothing is imported here.
"""
