// Compiled into each plugin built here: fails the build unless the frozen 1.3 headers, not the
// current SDK's, are the ones on its include path.
#include <usph/abi.h>

static_assert(USPH_ABI_MAJOR == 1 && USPH_ABI_MINOR == 3, "tests/abi_1_3 plugins must see the frozen ABI 1.3 headers");
