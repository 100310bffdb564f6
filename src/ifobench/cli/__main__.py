import sys

from ifobench.cli import main

sys.exit(main())
