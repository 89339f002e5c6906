from vrr.cli.main import main

raise SystemExit(main())
