// README: refused because the library does not export usph_plugin_entry (only another symbol).
#include <usph/abi.h>

extern "C" USPH_EXPORT int usph_not_an_entry(void) { return 42; }
