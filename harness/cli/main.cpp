#include "octbench/cli.h"

int main(int argc, char** argv) { return octb::run_cli(argc, argv); }
