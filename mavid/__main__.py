import sys

from mavid.cli import main

sys.exit(main())
