import sys

from zvshape_ros.cli import main

sys.exit(main())
