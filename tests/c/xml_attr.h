/* The attribute reader of the FMI 3.0 C test programs (fmi3_driver.c, fmi3_loop.c): enough XML
 * for the model descriptions this project writes. */
#ifndef EKA_TEST_XML_ATTR_H
#define EKA_TEST_XML_ATTR_H

#include <stdio.h>
#include <string.h>

/* The value of attribute `key` in the element starting at `el` (up to its '>'), into out. */
static int attr(const char *el, const char *key, char *out, size_t size) {
    char pat[64];
    const char *end = strchr(el, '>');
    const char *p;
    size_t len;
    snprintf(pat, sizeof pat, " %s=\"", key);
    p = strstr(el, pat);
    if (!p || !end || p > end) return 0;
    p += strlen(pat);
    len = (size_t)(strchr(p, '"') - p);
    if (len >= size) return 0;
    memcpy(out, p, len);
    out[len] = '\0';
    return 1;
}

#endif
