from codesign.offline.run import main
import sys

sys.exit(main())
