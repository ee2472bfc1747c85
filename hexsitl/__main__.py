"""`python -m hexsitl` runs the command line."""
from hexsitl.cli.main import main

main()
