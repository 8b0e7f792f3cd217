"""Scan-path workbench: robot scan paths for a 2-D laser profile scanner from a CAD mesh.

Packages, lowest first (each may import only those before it; docs/architecture.md has the picture):
errors/frames/params/resources <- part <- plan <- catalog (benchparts, parts by name) <- robot <- export <- sim
<- ui | bench <- cli. Only cli imports ui (and bench.browser, to time it); nothing imports cli.
Nothing is imported here, so ``import workbench`` is free.
"""

__version__ = "0.1.0"
