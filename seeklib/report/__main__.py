import sys

from seeklib.report.cli import main

sys.exit(main())
