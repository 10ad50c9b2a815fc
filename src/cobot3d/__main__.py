from cobot3d.cli import main

main()
