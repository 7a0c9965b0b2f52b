/* A valid shared library that exports no FMI function: an FMU binary "without symbols". */
int iqv_not_an_fmu = 1;
