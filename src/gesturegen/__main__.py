from gesturegen.cli import main

raise SystemExit(main())
