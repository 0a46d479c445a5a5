import sys

from microrobot.interface.cli import main

sys.exit(main())
