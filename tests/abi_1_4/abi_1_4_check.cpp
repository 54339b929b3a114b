// Compiled into each plugin built here: fails the build unless the frozen 1.4 headers, not the
// current SDK's, are the ones on its include path.
#include <usph/abi.h>

static_assert(USPH_ABI_MAJOR == 1 && USPH_ABI_MINOR == 4, "tests/abi_1_4 plugins must see the frozen ABI 1.4 headers");
