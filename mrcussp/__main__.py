from mrcussp.cli import main

raise SystemExit(main())
