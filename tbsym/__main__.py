from tbsym.cli import console_main

console_main()
