// README: refused because usph_plugin_entry returns NULL.
#include <usph/abi.h>

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t, uint32_t) { return nullptr; }
