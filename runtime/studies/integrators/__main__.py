"""``python3 -m hapgen.runtime.studies.integrators``: the study's command line."""
import sys

from hapgen.runtime.studies.integrators.cli import main

sys.exit(main())
