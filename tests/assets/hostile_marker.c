/* A shared library that proves it was loaded: its constructor writes the file named by the
 * environment variable IQV_HOSTILE_MARKER.  The hostile-FMU tests place it OUTSIDE an FMU's
 * extraction folder and point a modelIdentifier with "../" at it: the host must never load it. */
#include <stdio.h>
#include <stdlib.h>

__attribute__((constructor)) static void iqv_hostile_marker(void)
{
    const char *path = getenv("IQV_HOSTILE_MARKER");
    if (path != NULL) {
        FILE *f = fopen(path, "w");
        if (f != NULL) {
            fputs("loaded\n", f);
            fclose(f);
        }
    }
}
