# Marks typecheck/hexsitl as the hexsitl package for mypy; the real hexsitl/__init__.py is found first on mypy_path.
