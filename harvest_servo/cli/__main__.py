"""``python -m harvest_servo.cli``: the same as the ``harvest-servo`` console script."""

from harvest_servo.cli import main

raise SystemExit(main())
