/* main.c: the one entry point of the firmware, host and MCU alike: the board, then the node loop. */
#include "platform.h"
#include "fw_node.h"

int main(void)
{
    plat_init();
    plat_exit(fw_node_run());
    return 0;
}
