import sys

from vibrotrack.pipeline.cli import main

sys.exit(main())
