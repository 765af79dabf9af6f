from elmcal.cli import main

raise SystemExit(main())
