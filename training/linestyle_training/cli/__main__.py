from linestyle_training.cli import main

main()
