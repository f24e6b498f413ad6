import sys

from stepstone.cli import main

sys.exit(main())
