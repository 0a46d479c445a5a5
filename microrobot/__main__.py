import sys

from microrobot.cli import main

sys.exit(main())
