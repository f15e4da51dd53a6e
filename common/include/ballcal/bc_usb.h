/*
 * USB identity of the ballcal link gadget (docs/SPEC-link.md, "USB"): one
 * vendor-specific interface with a bulk OUT endpoint (host -> board) and a
 * bulk IN endpoint (board -> host), carrying the link byte stream.
 */
#ifndef BALLCAL_BC_USB_H
#define BALLCAL_BC_USB_H

#define BC_USB_VID 0x1D6Bu           /* Linux Foundation */
#define BC_USB_PID 0x0104u           /* Multifunction Composite Gadget (FunctionFS) */
#define BC_USB_INTERFACE_CLASS 0xFFu /* vendor specific */
#define BC_USB_BULK_MPS_HS 512u
#define BC_USB_BULK_MPS_FS 64u

#endif
