from linestyle.cli import main

main()
