"""CAD input: STEP/IGES through OpenCASCADE (reader.py, extra ``workbench[cad]``) and the B-rep faces
a part keeps per triangle, their classification and colours (faces.py, numpy only)."""
