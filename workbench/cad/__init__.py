"""CAD input: STEP/IGES through OpenCASCADE (reader.py, extra ``workbench[cad]``), the B-rep faces (brep.py)
a part keeps per triangle, their classification and colours (faces.py, numpy only)."""
